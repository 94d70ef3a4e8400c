//! # ebpilco-macros
//!
//! `#[plugin(...)]`, re-exported as `ebpilco_api::plugin`: one attribute on a plugin's
//! trait impl registers it twice over — with `typetag`, so a config's
//! `type = "Name"` builds it, and in ebpilco's registry of
//! [`PluginInfo`](../ebpilco_api/registry/struct.PluginInfo.html), so `ebpilco plugins`
//! lists it with its summary and example and the tests build every example. The
//! two cannot drift apart: the name and the kind both come from the impl.
#![warn(missing_docs)]

use proc_macro::TokenStream;
use quote::quote;
use syn::{ItemImpl, LitStr, Type, parse_macro_input};

/// The config kind of each plugin trait (the table a plugin of it is written under).
const KINDS: [(&str, &str); 6] = [
    ("Plant", "plant"),
    ("DynamicsModel", "model"),
    ("Cost", "cost"),
    ("TrajectoryOptimizer", "optimizer"),
    ("Policy", "policy"),
    ("Stage", "stage"),
];

/// Registers the implementing type of a plugin trait (`Plant`, `DynamicsModel`,
/// `Cost`, `TrajectoryOptimizer`, `Policy`, `Stage`) under its own type name:
///
/// ```ignore
/// #[ebpilco_api::plugin(
///     summary = "the MC-PILCO cart-pole as an ODE",
///     example = "type = \"CartPoleOde\"\n",
/// )]
/// impl Plant for CartPoleOde { /* … */ }
/// ```
///
/// expands to `#[typetag::serde] impl Plant for CartPoleOde { … }` and the
/// submission of `PluginInfo { kind: "plant", name: "CartPoleOde", summary, example }`.
/// `path_keys = ["urdf"]` also registers the table's keys that hold file paths
/// (`ebpilco_api::registry::PathKeys`). The crate must depend on `typetag`.
#[proc_macro_attribute]
pub fn plugin(args: TokenStream, item: TokenStream) -> TokenStream {
    let imp = parse_macro_input!(item as ItemImpl);
    let (mut summary, mut example, mut path_keys) = (None, None, Vec::<LitStr>::new());
    let parser = syn::meta::parser(|meta| {
        if meta.path.is_ident("summary") {
            summary = Some(meta.value()?.parse::<LitStr>()?);
        } else if meta.path.is_ident("example") {
            example = Some(meta.value()?.parse::<LitStr>()?);
        } else if meta.path.is_ident("path_keys") {
            let list: syn::ExprArray = meta.value()?.parse()?;
            for e in list.elems {
                match e {
                    syn::Expr::Lit(syn::ExprLit {
                        lit: syn::Lit::Str(s),
                        ..
                    }) => path_keys.push(s),
                    other => return Err(syn::Error::new_spanned(other, "expected a string literal")),
                }
            }
        } else {
            return Err(meta.error("expected `summary = \"…\"`, `example = \"…\"` or `path_keys = [\"…\"]`"));
        }
        Ok(())
    });
    parse_macro_input!(args with parser);
    match expand(&imp, summary, example, &path_keys) {
        Ok(tokens) => tokens.into(),
        Err(e) => e.to_compile_error().into(),
    }
}

fn expand(
    imp: &ItemImpl,
    summary: Option<LitStr>,
    example: Option<LitStr>,
    path_keys: &[LitStr],
) -> syn::Result<proc_macro2::TokenStream> {
    let span = proc_macro2::Span::call_site();
    let summary = summary.ok_or_else(|| syn::Error::new(span, "#[plugin] needs `summary = \"…\"`"))?;
    let example = example.ok_or_else(|| syn::Error::new(span, "#[plugin] needs `example = \"…\"`"))?;
    let Some((_, trait_path, _)) = &imp.trait_ else {
        return Err(syn::Error::new_spanned(
            &imp.self_ty,
            "#[plugin] goes on a plugin trait's impl",
        ));
    };
    let trait_name = trait_path
        .segments
        .last()
        .map(|s| s.ident.to_string())
        .unwrap_or_default();
    let Some(kind) = KINDS.iter().find(|(t, _)| *t == trait_name).map(|(_, k)| *k) else {
        return Err(syn::Error::new_spanned(
            trait_path,
            "#[plugin] registers impls of Plant, DynamicsModel, Cost, TrajectoryOptimizer, Policy or Stage",
        ));
    };
    let name = match &*imp.self_ty {
        Type::Path(p) => p.path.segments.last().map(|s| s.ident.to_string()),
        _ => None,
    }
    .ok_or_else(|| syn::Error::new_spanned(&imp.self_ty, "#[plugin] needs a named type"))?;
    let paths = (!path_keys.is_empty()).then(|| {
        quote! {
            ::ebpilco_api::inventory::submit! {
                ::ebpilco_api::registry::PathKeys { name: #name, keys: &[#(#path_keys),*] }
            }
        }
    });
    Ok(quote! {
        #[::typetag::serde]
        #imp

        ::ebpilco_api::inventory::submit! {
            ::ebpilco_api::PluginInfo { kind: #kind, name: #name, summary: #summary, example: #example }
        }
        #paths
    })
}
